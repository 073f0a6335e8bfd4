"""osimcal.scaling"""
