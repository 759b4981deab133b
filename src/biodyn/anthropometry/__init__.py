"""biodyn.anthropometry"""
