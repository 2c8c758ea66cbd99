"""The vehicle link: connections from URLs, the mission protocol, and vehicle commands."""
