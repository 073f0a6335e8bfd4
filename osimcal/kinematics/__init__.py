"""osimcal.kinematics"""
