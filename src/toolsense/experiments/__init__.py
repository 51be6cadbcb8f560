"""toolsense.experiments"""
