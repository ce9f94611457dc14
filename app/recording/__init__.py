"""Sessions on disk: the crash-safe XDF recorder, the player, BIDS export, session files."""
