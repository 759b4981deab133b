"""biodyn.simulation"""
