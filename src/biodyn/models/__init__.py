"""biodyn.models"""
