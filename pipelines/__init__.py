"""Pure image and geometry processing for IIW. Never imports the server, never touches a database."""
