UPDATE scenarios SET id = NULL;
