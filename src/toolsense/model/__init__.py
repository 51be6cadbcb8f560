"""toolsense.model"""
