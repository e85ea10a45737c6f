"""The loop for other tools: exported as FMUs and an SSP, and an SSP run back."""
