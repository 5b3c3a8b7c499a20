"""Headless rendering (Mitsuba 3 backend), images, video."""
