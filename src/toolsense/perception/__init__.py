"""toolsense.perception"""
