"""biodyn.bench"""
