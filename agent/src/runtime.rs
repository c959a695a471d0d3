//! iceoryx2 adapter (todo)
