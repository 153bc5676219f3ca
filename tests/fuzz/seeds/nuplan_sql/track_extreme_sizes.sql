UPDATE track SET length = -1e308, width = 9e307;
