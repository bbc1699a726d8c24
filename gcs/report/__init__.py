"""Run directories (summary.json, events.jsonl, trace.jsonl) and the paper's four figures."""
