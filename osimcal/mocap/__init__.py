"""osimcal.mocap"""
