UPDATE scenario_payloads SET codec = 'protobuf', data = X'0A0362616412';
