UPDATE scenario_payloads SET data = substr(data, 1, length(data) / 2);
