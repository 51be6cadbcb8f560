"""toolsense.data"""
