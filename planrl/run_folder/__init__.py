"""A run folder: what its fit records (``records``) and how ``planrl fit`` claims, resumes or refuses it
(``claim``)."""
