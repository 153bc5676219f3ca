UPDATE log SET map_version = NULL, location = '';
