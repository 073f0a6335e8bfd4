"""Convert a trial (.c3d or .trc) to an OpenSim .trc (mm): rotate, fill gaps, filter, rename.

Order of operations: rename by mapping -> lab rotation -> gap filling -> low-pass filter -> write.
Memory: a .trc input without filtering or gap filling is streamed chunk by chunk (bounded by
the chunk size, whatever the trial length). Filtering and gap filling need whole signals: the
trial is read into one (N, M, 3) buffer and processed in place one marker at a time, so the
extra memory is that of one marker. The output is written atomically and never onto the input.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..atomic import atomic_write, refuse_overwrite_input
from ..errors import ConfigError, MocapFormatError
from .c3d import read_c3d
from .filtering import fill_gaps as _fill_gaps
from .filtering import lowpass, sampled_runs
from .matching import match_markers, read_mapping, resolve_labels
from .trajectories import MarkerTrajectories, check_vertical, lab_rotation
from .trc import DEFAULT_CHUNK, TrcWriter, count_trc_frames, iter_trc_chunks, read_trc_arrays

__all__ = ["convert_trial", "ConvertSummary", "SUPPORTED_INPUTS"]

SUPPORTED_INPUTS = (".c3d", ".trc")
#: height used by the vertical-axis sanity check (no model here); only gross errors are flagged.
NOMINAL_HEIGHT_M = 1.75


@dataclass(frozen=True)
class ConvertSummary:
    """What `convert_trial` wrote."""

    output: str
    n_frames: int
    n_markers: int
    rotation: list
    filter_hz: float | None
    gaps_filled: int
    streamed: bool
    dropped: tuple = ()  # unlabelled points left out


def _output_names(names, mapping, source: str) -> list[str]:
    """Names after renaming by `mapping` (unmapped markers keep theirs); errors name the markers.
    A mapping key may be a label as in the file, before its ``Subject:`` prefix was stripped."""
    if not mapping:
        return list(names)
    mapping = resolve_labels(mapping, names)
    targets = [mapping.get(n, n) for n in names]
    match = match_markers(names, list(dict.fromkeys([*targets, *mapping.values()])), mapping, strip_prefix=False)
    renamed = {d: m for d, m in match.pairs}
    if len(renamed) != len(names):
        raise ConfigError(f"{source}: the mapping leaves markers without a name: "
                          f"{', '.join(n for n in names if n not in renamed)}")
    return [renamed[n] for n in names]


def _stream_trc(input, output, R, mapping, chunk_frames) -> ConvertSummary:
    n_frames = count_trc_frames(input)
    chunks = iter_trc_chunks(input, chunk_frames)
    first = next(chunks)  # header and first rows are checked before anything is written
    names = _output_names(first.names, mapping, str(input))
    check_vertical(first.rotated(R), NOMINAL_HEIGHT_M)
    with atomic_write(output, inputs=[input]) as handle:
        writer = TrcWriter(handle, names, first.rate, n_frames, first_frame=first.metadata.get("first_frame", 1),
                           file_name=Path(output).name)
        for chunk in itertools.chain([first], chunks):
            writer.write(chunk.times, chunk.positions @ R.T)
        writer.close()
    return ConvertSummary(str(output), n_frames, len(names), R.tolist(), None, 0, True)


def _load_whole(input, strip_prefix=True):
    """(times, names, writable positions (N, M, 3) m, rate, metadata) in one buffer."""
    if Path(input).suffix.lower() == ".c3d":
        traj = read_c3d(input, strip_prefix=strip_prefix)
        return np.array(traj.times), traj.names, np.array(traj.positions), traj.rate, traj.metadata
    times, positions, first = read_trc_arrays(input)
    return times, first.names, positions, first.rate, first.metadata


def _convert_whole(input, output, R, filter_hz, max_gap, mapping, chunk_frames, keep_unlabelled=True,
                   strip_prefix=True) -> ConvertSummary:
    times, names, positions, rate, meta = _load_whole(input, strip_prefix)
    dropped = () if keep_unlabelled else tuple(n for n in meta.get("unlabelled", ()) if n in names)
    if dropped:
        keep = [i for i, n in enumerate(names) if n not in dropped]
        names, positions = [names[i] for i in keep], positions[:, keep]
        if not names:
            raise MocapFormatError(input, f"every point is unlabelled ({', '.join(dropped)}): nothing to write "
                                          "(--keep-unlabelled writes them)")
    names = _output_names(names, mapping, str(input))
    use = " and ".join(w for w, on in (("gap-filled", max_gap), ("filtered", filter_hz)) if on)
    gaps_filled, runs = 0, sampled_runs(times, rate, str(input), use) if use else None
    for m in range(positions.shape[1]):  # one marker at a time: bounded extra memory
        xyz = positions[:, m, :] @ R.T
        if max_gap:
            before = np.isnan(xyz[:, 0]).sum()
            for a, b in runs:  # a gap is not filled across a hole of the time column
                xyz[a:b] = _fill_gaps(xyz[a:b], times[a:b], max_gap)
            gaps_filled += int(before - np.isnan(xyz[:, 0]).sum())
        if filter_hz:
            xyz = lowpass(xyz, rate, filter_hz, source=str(input), runs=runs)
        positions[:, m, :] = xyz
    view = MarkerTrajectories(times, names, positions, rate, str(input), dict(meta, lab_rotation=R.tolist()))
    check_vertical(view, NOMINAL_HEIGHT_M)
    with atomic_write(output, inputs=[input]) as handle:
        writer = TrcWriter(handle, names, rate, len(times), first_frame=meta.get("first_frame", 1),
                           file_name=Path(output).name)
        for start in range(0, len(times), chunk_frames):
            writer.write(times[start:start + chunk_frames], positions[start:start + chunk_frames])
        writer.close()
    return ConvertSummary(str(output), len(times), len(names), R.tolist(), filter_hz, gaps_filled, False, dropped)


def convert_trial(input, output, *, rotate=None, filter_hz=None, fill_gaps=0, mapping=None, keep_unlabelled: bool = True,
                  chunk_frames: int = DEFAULT_CHUNK, strip_prefix: bool = True) -> ConvertSummary:
    """Convert `input` (.c3d or .trc) to the .trc `output` in mm.

    Parameters
    ----------
    input, output : paths; `output` must end in .trc and must not be `input`.
    rotate : lab -> model rotation, see `lab_rotation` ('zup', 'none', 9 numbers, 3x3).
    filter_hz : zero-lag 4th-order (designed) Butterworth cut-off in Hz, None = no filtering.
    fill_gaps : fill gaps up to this many frames by cubic spline (0 = none), before filtering.
    mapping : {lab label: new name} or a TOML mapping file; unmapped markers keep their names.
    keep_unlabelled : False leaves out a .c3d's unlabelled points (``metadata['unlabelled']``,
        Vicon's ``*49``...); the CLI's default, ``--keep-unlabelled`` keeps them.
    strip_prefix : drop a .c3d's ``Subject:`` label prefixes (False: ``--keep-prefix``).

    Returns a ConvertSummary. Raises MocapFormatError / ConfigError (naming the file) before
    anything is written.
    """
    input, output = Path(input), Path(output)
    suffix = input.suffix.lower()
    if suffix not in SUPPORTED_INPUTS:
        raise MocapFormatError(input, f"cannot convert '{suffix or input.name}' files (supported: "
                                      f"{', '.join(SUPPORTED_INPUTS)})")
    if output.suffix.lower() != ".trc":
        raise ConfigError(f"output {output} must be a .trc file")
    refuse_overwrite_input(output, [input])
    if not input.is_file():
        raise FileNotFoundError(2, "no such file", str(input))
    R = lab_rotation(rotate)
    if isinstance(mapping, (str, Path)):
        mapping = read_mapping(mapping)
    if fill_gaps is None or int(fill_gaps) < 0:
        raise ConfigError(f"--fill-gaps must be >= 0 frames, got {fill_gaps}")
    if filter_hz is not None and not filter_hz > 0:
        raise ConfigError(f"--filter must be a cut-off > 0 Hz, got {filter_hz}")
    if suffix == ".trc" and not filter_hz and not fill_gaps:
        return _stream_trc(input, output, R, mapping, chunk_frames)
    return _convert_whole(input, output, R, filter_hz, int(fill_gaps), mapping, chunk_frames, keep_unlabelled, strip_prefix)
