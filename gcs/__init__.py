"""Ground-station command line: checks formations against the document's conditions (and, in
later issues, finds, commands, uploads, watches, records and plots)."""
