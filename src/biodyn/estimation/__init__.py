"""biodyn.estimation"""
