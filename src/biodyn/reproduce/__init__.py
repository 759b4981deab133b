"""biodyn.reproduce"""
