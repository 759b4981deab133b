"""biodyn.dynamics"""
