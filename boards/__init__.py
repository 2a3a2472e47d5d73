"""Board platforms (the Digilent Spartan-3 Starter Board arrives with the top-level issue)."""
