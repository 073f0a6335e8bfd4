"""Pair the markers of a trial with the markers of a model: by name, by a mapping, by case.

Order of matching: (1) exact names, (2) the mapping (lab label -> model name) for the data
markers left, (3) optionally, names equal ignoring case. ``Subject:`` prefixes are stripped
from data names and mapping keys first. A mapping naming a marker absent from the data or the
model, or contradicting an exact match, is an error that names the markers.

Mapping file (TOML), either top-level pairs or a ``[markers]`` table; quote labels that hold
dots, since TOML reads ``R.ASIS = ...`` as a nested table::

    [markers]
    LASI = "L.ASIS"
    "R.Knee" = "RKNE"
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import ConfigError
from .trajectories import KEEP_PREFIX, MarkerTrajectories, strip_subject_prefix

__all__ = ["MarkerMatch", "match_markers", "apply_match", "read_mapping"]


def _toml():
    try:
        import tomllib  # noqa: PLC0415  (Python >= 3.11)
    except ModuleNotFoundError:
        try:
            import tomli as tomllib  # noqa: PLC0415
        except ModuleNotFoundError:
            raise ConfigError("reading a TOML mapping needs Python >= 3.11 (tomllib) or the 'tomli' package "
                              "(pip install tomli)") from None
    return tomllib


def read_mapping(path) -> dict[str, str]:
    """Read a TOML mapping file into {lab label: model marker name}."""
    tomllib = _toml()
    try:
        with open(path, "rb") as handle:
            doc = tomllib.load(handle)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    table = doc["markers"] if isinstance(doc.get("markers"), dict) else doc
    mapping = {}
    for key, value in table.items():
        if not isinstance(value, str):
            hint = " (quote labels that contain dots: \"R.ASIS\" = ...)" if isinstance(value, dict) else ""
            raise ConfigError(f"{path}: mapping entry {key!r} must map to a model marker name (a string), "
                              f"got {type(value).__name__}{hint}")
        mapping[key] = value
    if not mapping:
        raise ConfigError(f"{path}: the mapping is empty (expected `label = \"model_marker\"` lines)")
    return mapping


@dataclass
class MarkerMatch:
    """Result of `match_markers`.

    pairs : [(data name as in the trial, model name)], in model order.
    model_without_data : model markers no data marker matched.
    data_unmatched : data markers not used.
    how : {model name: 'exact' | 'mapping' | 'case'}.
    """

    pairs: list = field(default_factory=list)
    model_without_data: list = field(default_factory=list)
    data_unmatched: list = field(default_factory=list)
    how: dict = field(default_factory=dict)

    def report(self) -> str:
        counts = {k: sum(1 for v in self.how.values() if v == k) for k in ("exact", "mapping", "case")}
        n_model = len(self.pairs) + len(self.model_without_data)
        detail = ", ".join(f"{n} {k}" for k, n in counts.items() if n)
        lines = [f"matched {len(self.pairs)} of {n_model} model markers ({detail or 'none'})"]
        if self.model_without_data:
            lines.append(f"model markers without data ({len(self.model_without_data)}): "
                         + ", ".join(self.model_without_data))
        if self.data_unmatched:
            lines.append(f"data markers not used ({len(self.data_unmatched)}): " + ", ".join(self.data_unmatched))
        return "\n".join(lines)


def resolve_labels(mapping: dict, names) -> dict:
    """`mapping` with each key that is not one of `names` but is a ``Subject:`` label of one
    (``Daphnee:ASISr`` for ``ASISr``, the prefix stripped when the trial was read) replaced by it."""
    names = set(names)
    out = {}
    for key, value in mapping.items():
        bare = strip_subject_prefix(key)[0]
        out[bare if key not in names and bare in names else key] = value
    return out


def match_markers(data_names, model_names, mapping=None, strip_prefix: bool = True,
                  case_insensitive: bool = False) -> MarkerMatch:
    """Pair data marker names with model marker names.

    Parameters
    ----------
    data_names : names in the trial.
    model_names : names in the model.
    mapping : {lab label: model name}, or a path to a TOML mapping file (see module docstring).
    strip_prefix : strip ``Subject:`` prefixes from data names and mapping keys.
    case_insensitive : finally pair names equal ignoring case (only when unambiguous).
    """
    source = ""
    if isinstance(mapping, (str, Path)):
        source = f"{mapping}: "
        mapping = read_mapping(mapping)
    mapping = dict(mapping or {})
    data_names, model_names = list(data_names), list(model_names)
    bare = {(strip_subject_prefix(d)[0] if strip_prefix else d): d for d in data_names}
    if len(bare) != len(set(data_names)):
        stripped = [strip_subject_prefix(d)[0] for d in data_names]
        dups = sorted({b for b in stripped if stripped.count(b) > 1})
        raise ConfigError(f"stripping subject prefixes makes data markers equal ({', '.join(dups)}): "
                          f"{KEEP_PREFIX}")
    model_set = set(model_names)
    if strip_prefix:
        mapping = {strip_subject_prefix(k)[0]: v for k, v in mapping.items()}
    mapping = resolve_labels(mapping, bare)

    no_data = sorted(k for k in mapping if k not in bare)
    no_model = sorted(v for v in mapping.values() if v not in model_set)
    problems = []
    if no_data:
        problems.append(f"names data markers the trial does not have: {', '.join(no_data)}")
    if no_model:
        problems.append(f"names model markers the model does not have: {', '.join(no_model)}")
    targets = list(mapping.values())
    twice = sorted({v for v in targets if targets.count(v) > 1})
    if twice:
        problems.append(f"maps several lab labels onto the same model marker: {', '.join(twice)}")
    if problems:
        raise ConfigError(f"{source}the marker mapping " + "; ".join(problems))

    chosen: dict[str, tuple[str, str]] = {}  # model name -> (data name, how)
    for b, d in bare.items():
        if b in model_set and b not in mapping:
            chosen[b] = (d, "exact")
    clash = sorted(f"{k} -> {v} (but {chosen[v][0]} matches {v} by name)" for k, v in mapping.items() if v in chosen)
    if clash:
        raise ConfigError(f"{source}the marker mapping contradicts exact name matches: {'; '.join(clash)}")
    for k, v in mapping.items():
        chosen[v] = (bare[k], "mapping")
    if case_insensitive:
        used = {d for d, _ in chosen.values()}
        free_data = {}
        for b, d in bare.items():
            if d not in used:
                free_data.setdefault(b.lower(), []).append(d)
        free_model = {}
        for m in model_names:
            if m not in chosen:
                free_model.setdefault(m.lower(), []).append(m)
        for key, models in free_model.items():
            if len(models) == 1 and len(free_data.get(key, [])) == 1:
                chosen[models[0]] = (free_data[key][0], "case")

    pairs = [(chosen[m][0], m) for m in model_names if m in chosen]
    used = {d for d, _ in pairs}
    return MarkerMatch(
        pairs=pairs,
        model_without_data=[m for m in model_names if m not in chosen],
        data_unmatched=[d for d in data_names if d not in used],
        how={m: chosen[m][1] for _, m in pairs},
    )


def apply_match(traj: MarkerTrajectories, match: MarkerMatch) -> MarkerTrajectories:
    """Only the matched markers of `traj`, renamed to their model names (model order)."""
    if not match.pairs:
        raise ConfigError(f"{traj.source or 'trajectories'}: no marker matches the model")
    selected = traj.select([d for d, _ in match.pairs])
    renamed = {d: m for d, m in match.pairs if d != m}
    meta = dict(traj.metadata, renamed=renamed) if renamed else traj.metadata
    return dataclasses.replace(selected, names=tuple(m for _, m in match.pairs), metadata=meta)
