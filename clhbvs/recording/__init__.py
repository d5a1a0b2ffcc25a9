"""Writers and readers of run logs (MCAP now; Rerun later) behind one small sink interface."""
