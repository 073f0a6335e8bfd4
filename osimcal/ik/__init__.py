"""osimcal.ik"""
