"""toolsense.control"""
