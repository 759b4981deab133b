"""biodyn.kinematics"""
