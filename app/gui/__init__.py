"""The session GUI (pyqtgraph on PySide6): a pure view over session snapshots."""
