UPDATE scenario_payloads SET data = NULL;
