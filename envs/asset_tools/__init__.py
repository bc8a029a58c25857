"""Tools that check and show the procedural asset library: physical validity, variety, a contact sheet."""
