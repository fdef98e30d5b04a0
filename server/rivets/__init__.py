"""Rivets found by the IIW detector: stored per processing run, listed per flight, one with its sightings."""
