"""The MovingAI warehouse maps and scenarios shipped as package data (see README.md here)."""
