"""fmu_build"""
