"""biodyn.io"""
