//! L-systems in the notation of *The Algorithmic Beauty of Plants*.
