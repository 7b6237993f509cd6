// The studio page: the session token from the URL goes on every request as X-Studio-Token.
export const token = new URLSearchParams(location.search).get("token");

export async function api(path, options = {}) {
  const headers = { "X-Studio-Token": token, ...(options.headers || {}) };
  const response = await fetch(path, { ...options, headers });
  if (!response.ok) {
    const { error } = await response.json();
    throw new Error(error);
  }
  return response;
}
