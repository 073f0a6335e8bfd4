"""osimcal.calibration"""
