"""osimcal.mesh"""
