"""Record Zenoh traffic to MCAP, play it back, read and mend MCAP files."""
