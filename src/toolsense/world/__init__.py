"""toolsense.world"""
