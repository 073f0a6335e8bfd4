"""osimcal.report"""
