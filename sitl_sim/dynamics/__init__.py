"""The plant and the world it touches (pure): dynamics, wind, ground, contacts, crashes."""
