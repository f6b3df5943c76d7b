"""MAVLink FTP, answered as a system without a file system: a prompt NAK.

MAVProxy and QGroundControl try parameter download over FTP first; a NAK lets them fall back to
PARAM_REQUEST_LIST at once (unanswered, MAVProxy waits out its FTP time-out). TerminateSession
and ResetSessions are acknowledged (nothing is open), every other opcode is NAKed: FileNotFound
for opens and lists, Fail otherwise.
"""

from pymavlink.dialects.v20 import common as M

ACK, NAK = 128, 129


def reply(msg):
    """The answer to a FILE_TRANSFER_PROTOCOL request ``msg``, addressed to its sender."""
    pl = list(msg.payload)
    seq = pl[0] | (pl[1] << 8)
    session, opcode = pl[2], pl[3]
    out = [0] * 251
    out[0], out[1] = (seq + 1) & 0xFF, ((seq + 1) >> 8) & 0xFF
    out[2], out[5] = session, opcode
    if opcode in (1, 2):  # TerminateSession, ResetSessions: nothing open, fine
        out[3], out[4] = ACK, 0
    else:  # NAK: no file system here (FileNotFound for opens/lists, else Fail)
        out[3], out[4] = NAK, 1
        out[12] = 10 if opcode in (3, 4, 6, 11, 15) else 1
    return M.MAVLink_file_transfer_protocol_message(0, msg.get_srcSystem(), msg.get_srcComponent(), out)
