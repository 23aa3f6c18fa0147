"""The ground-station core that gcs fly and gcs tui drive (events, missions, fleet, flight);
it uses the link layer (gcs.link) and never imports textual."""
