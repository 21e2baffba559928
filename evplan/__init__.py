"""evplan"""
