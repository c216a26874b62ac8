"""The UGV brick storage: layout core and the storage service."""
