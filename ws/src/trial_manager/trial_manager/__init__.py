"""The trial manager node (RunTrial action, failures, scoring, recording) and the script-facing client."""
