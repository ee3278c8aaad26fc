"""The paper's numerical studies (``chronos-sim <study>``)."""
