"""The web teach pendant: session state (manual and automatic motion, watchdog), teach targets, web layer."""
