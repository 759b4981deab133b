"""biodyn.report"""
